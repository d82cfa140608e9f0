"""sherlearn as lerobot plugins: the SHER pair as a lerobot ``Robot``, the input devices and the
scripted surgeon as ``Teleoperator``\\ s, the vessel-following trial as an ``EnvConfig``.

lerobot 0.6.1 imports every installed *distribution* whose name starts with ``lerobot_robot_``,
``lerobot_teleoperator_`` or ``lerobot_env_`` (``register_third_party_plugins``); importing one
registers its configs (``--robot.type=sher_sim``, ``--teleop.type=sher_scripted``,
``--env.type=sher``). The three top-level packages (``lerobot_robot_sher``,
``lerobot_teleoperator_sher``, ``lerobot_env_sher``) are thin: the code is here::

    lerobot-record / -teleoperate / -replay                 lerobot-eval
      teleop.get_action() or dataset action (12 names)        policy(observation) -> (B, 12)
                 |                                                      |
      SherRobot.send_action: dict -> nominal twist (12,)     SherEnvConfig's gym env:
        -> SafetyLayer.tick -> SafeCommand                     sherlearn/VesselFollowing-v0
        -> backend.apply (SimPair / RosPair)                   (its step: the same safety layer)
      returns the applied twist                                         |
                 |                                            observation.state, .sclera_force, ...
      get_observation: flat {name: float}

Nothing here is imported by ``import sherlearn``: lerobot and torch load only when a plugin does.
"""
