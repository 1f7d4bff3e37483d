"""Performance benchmarks, outside the installed library: each prints ratios against a peer measured in
the same run (never a timed unit test). Run from the repository root: ``python -m benchmarks buffers`` or
``python -m benchmarks learner [--json]`` (``make bench`` runs both). Their recorded results live in
``benchmarks/README.md``, beside the command and machine that produced them."""
