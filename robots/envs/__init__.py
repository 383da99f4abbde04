"""ShadowHand environments (registered by ``haoi_envs`` as ``haoi_envs/<Category>-Shadow-v0``)."""
