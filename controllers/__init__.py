"""controllers: what drives the robot. Every controller offers SB3's
``predict(obs, state=None, episode_start=None, deterministic=False)`` so the scripted ones and
PPO plug into the same evaluation code; :mod:`controllers.safety` is the clearance check they
share (the scripted controller's own, the shield the PPO policy runs behind).
"""
