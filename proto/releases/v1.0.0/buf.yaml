# A released proto, the baseline of `buf breaking` (tools/proto_release.py): a workspace of its own.
version: v2
