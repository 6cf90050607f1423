"""Fast exact filtering in JAX: the engine that makes decisions (to come)."""
