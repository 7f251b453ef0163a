"""Planning costs built on :mod:`estimation` (predicted final error, sampled, Gramian)."""
