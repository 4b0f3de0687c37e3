"""LCM types, codecs, bridges and emulators of the SSM testbed's hardware path."""

DEFAULT_LCM_URL = "udpm://239.255.76.67:7667?ttl=0"
"""LCM's own default, written out: ttl=0 keeps every datagram on this host."""
