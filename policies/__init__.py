"""policies: the token model (tokenizer and manipulation language model) and imitation learning.

This package imports ``haoi_envs`` and never ``robots``; it reads datasets and writes
checkpoints as documented files.
"""
