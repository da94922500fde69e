"""Code generated from proto/digitact/v1 (tools/make_proto.py)."""
