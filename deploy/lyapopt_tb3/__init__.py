"""lyapopt on a TurtleBot3 (docs/robot.md): the rclpy controller node ``lyapopt-tb3`` (``node``), the
simulated Burger ``lyapopt-tb3-sim`` (``sim``) and the trial logs (``trial``).

Only ``node``, ``sim`` and ``_ros`` import rclpy; ``law``, ``params``, ``convert`` and
``trial`` are plain Python/JAX, so ``lyapopt compare`` reads logs without ROS.
"""
