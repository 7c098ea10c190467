"""Configuration files: scenario and campaign schemas, validated into frozen objects."""
