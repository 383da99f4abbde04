"""The ShadowHand side of haoi: the floating ShadowHand model and MANO-to-Shadow retargeting.

``robots`` may import ``haoi_envs``; ``haoi_envs`` never imports ``robots``.
"""
