"""Stage 4, the configuration as graphs: canonical keys, identification, enumeration."""
