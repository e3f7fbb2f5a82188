# The order of one pair of conflicting vehicles: `first` passes the conflict point
# before `second`.

string first
string second
