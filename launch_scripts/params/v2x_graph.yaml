# Defaults of the v2x graph's Rust nodes as ROS parameters (rcl's layout, node-name keys):
#   group_divider --ros-args --params-file launch_scripts/params/v2x_graph.yaml
# The values are the nodes' own defaults (each node's test checks that they agree); a flag on
# the command line wins over them, so the composition `v2x graph` prints stays in force.
# Parameter names are the flags with `_` (--dt-safe is dt_safe); docs/NODES.md lists them.
# Not set here: vehicle_id (per vehicle), llm_url, llm_model, transcript (no default).
/**:
  ros__parameters:
    log_level: info
/**/group_divider:
  ros__parameters:
    regroup_period: 1.0
    max_groups: 8
/**/vehicle_agent:
  ros__parameters:
    viewpoint_timeout: 2.0
    negotiation_deadline: 2.0
    mode: iign
    dt_safe: 1.5
    strict: false
    detect_range: 80.0
    reasoner: rule
    rule_margin: 1.0
/**/rsu_negotiator:
  ros__parameters:
    order_timeout: 6.0
    max_nodes: 2000000
    negotiation_deadline: 2.0
    mode: iign
    dt_safe: 1.5
    strict: false
    detect_range: 80.0
    reasoner: rule
    rule_margin: 1.0
/**/action_planner:
  ros__parameters:
    order_timeout: 10.0
    command_validity: 0.2
    anytime: false
    mode: iign
    dt_safe: 1.5
    strict: false
    detect_range: 80.0
