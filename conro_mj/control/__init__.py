"""Stage 5, motion from the identified structure: catalog and synthesized gaits, docking."""
