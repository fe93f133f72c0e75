"""gate_td3: TD3 training, evaluation and TFLite export for the gate task (docs/training.md)."""
