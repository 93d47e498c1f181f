"""Stage 6, the stages run end to end: pipeline, scenarios, Ray batches, tuning, recording."""
