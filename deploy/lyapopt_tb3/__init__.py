"""lyapopt on a TurtleBot3 (docs/robot.md): the rclpy controller node ``lyapopt-tb3`` (``node``, around
the loop ``loop.ControlLoop``) and the simulated Burger ``lyapopt-tb3-sim`` (``sim``, around
``robot_model.RobotModel``), the identification drive ``lyapopt-tb3-excite`` (``excite``, around
``drive_loop.DriveLoop``); ``inprocess`` runs a loop against the robot model in one process
without ROS. The trial logs and the recordings readers are ``controllers.field.trial`` and
``controllers.field.recordings`` (no ROS).

Only ``node``, ``sim``, ``excite`` and ``_ros`` import rclpy; ``loop``, ``drive_loop``, ``robot_model``,
``inprocess``, ``law``, ``params``, ``paramtable`` and ``convert`` are plain Python/JAX, so ``lyapopt
compare`` reads logs without ROS and the tests run the loops without it.
"""
