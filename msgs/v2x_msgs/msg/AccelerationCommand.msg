# Longitudinal command for one vehicle for the next control step.

# Vehicle id (VehicleState.id).
string vehicle_id

# Longitudinal acceleration to apply [m/s^2]; positive speeds up, negative brakes.
float64 acceleration

# Planned times at which the vehicle enters and leaves the conflict box [s], relative to
# the header stamp of the command array; NaN when the vehicle is already past the box.
float64 target_entry_time
float64 target_exit_time
