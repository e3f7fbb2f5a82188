# One exchange of an LLM reasoner with its model: the prompt, the reply, and what the
# reasoner made of it (nodes/llm transcript `Exchange`; `v2x experiment` writes these as
# each episode's exchanges.jsonl, which `--reasoner replay` reproduces).

uint8 VALIDATION_VALID=0
uint8 VALIDATION_INVALID=1
uint8 VALIDATION_FAILED=2

# stamp: simulation time of the frame the negotiation was computed from.
std_msgs/Header header

# The node that asked (a vehicle id, or "rsu") and the division negotiated.
string node
uint32 division_id

# Position in the asking node's transcript, from 0.
uint64 seq

# "viewpoint", "classify", "resolve" or "global_order".
string decision

# The vehicle (viewpoint), the group's members (classify, resolve) or "rsu".
string subject

# Negotiation round (resolve, global order); 0 for viewpoints and classification.
uint32 round

# Prompt template, name@version.
string template_id

# The model that answered, as the backend names it.
string model

# System and user prompt, verbatim.
string system_prompt
string user_prompt

# The reply JSON schema sent with the prompt (JSON text).
string reply_schema

# The raw reply text; has_reply is false when none came (timeout, HTTP error).
bool has_reply
string reply

# Seconds from sending to the reply or the failure (wall time).
float64 latency_s

uint32 prompt_tokens
uint32 completion_tokens

# VALIDATION_*: usable, a reply that could not be used, or no reply.
uint8 validation
# Why the reply was invalid or the call failed; empty when valid.
string validation_detail
