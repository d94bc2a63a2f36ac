"""Test harness for separate-host tests: network namespaces, a delaying TCP relay, echo probes."""
