"""The study's config: YAML -> frozen, validated dataclasses; errors name the key path."""
