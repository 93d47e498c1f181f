"""Stage 2, the simulated hardware: the one owner of MjData, IR beams, latch events."""
