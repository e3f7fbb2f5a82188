# What happened in one negotiation round, for logging and analysis.

uint8 LEVEL_INTRA_GROUP=0
uint8 LEVEL_INTER_GROUP=1

# stamp: simulation time at the end of the round.
std_msgs/Header header

# The division negotiated (GroupAssignment.division_id).
uint32 division_id

# The group negotiating (LEVEL_INTRA_GROUP); unused (0) for LEVEL_INTER_GROUP.
uint32 group_id

# LEVEL_*: inside one group (V2V) or between the groups at the roadside unit (V2I).
uint8 level

# Round number, from 1.
uint32 round

# Agreement on each conflicting pair in this round.
PairConsistency[] pairs

# Negotiation rules broken by the round's result, one line each (vehicle omitted or added,
# follower before its leader, cycle); empty when the result is feasible.
string[] rule_violations

# Name of the reasoner that was asked (e.g. "rule", "smollm2").
string reasoner

# The round's reasoner calls: each structured request and its reply as JSON, headed by its
# kind ("[classify]", "[resolve]", ...). What an LLM was actually sent (the rendered prompt)
# is in its ReasonerExchange messages.
string request
string reply

# True when the reasoner's answer was unusable and the deterministic fallback decided.
bool fallback

# True when this round closed the negotiation with a feasible order.
bool settled
