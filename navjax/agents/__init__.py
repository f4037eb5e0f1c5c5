"""Pure-JAX learners. Shared machinery: `networks`, `replay`, `normalizer`, `offpolicy` (the loop)."""
