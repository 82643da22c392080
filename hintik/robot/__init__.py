"""The robot side: what runs on a real arm with a real sensor.

Kinematics (:mod:`~hintik.robot.arm`), the scan's interface and heading
(:mod:`~hintik.robot.scan`), the planner, the fuzzy hints, the hint-input network,
the controllers, the guard and its limits, and the online controller
:class:`~hintik.robot.online.OnlineIK` that ties them into one step. Nothing here
imports the simulator (:mod:`hintik.sim`): the robot side knows the space only through
the scans it is given (``tests/test_architecture.py`` holds it to that).
"""
