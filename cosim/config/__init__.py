"""Configuration files: scenario and campaign schemas, validated into frozen records of values and
file hashes (what they refer to is loaded by the assembly, cosim.runs.assemble)."""
