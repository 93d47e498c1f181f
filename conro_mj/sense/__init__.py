"""Stage 3, what the modules learn over the IR links: firmware, discovery, the watch."""
