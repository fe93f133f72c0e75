"""gate_td3: TD3 agent (actor/critic networks, replay, training) for the gate task."""
