"""A MuJoCo physics plant of the TurtleBot3 Burger: a separate check of the kinematic robot model
(docs/physics-plant.md). The closed loop is the simulator's own controller update
(``controllers.controller.update``, jitted once for the batch, batch last); between two updates B
MuJoCo ``MjData`` copies (one per run) are stepped through the controller period, each a rigid
Burger rolling on a floor under gravity, its wheels driven by a model of the XL430-W250 velocity
loop behind the firmware's wheel commands (``controllers.robot.wheel_commands``, docs/robot.md).

``burger``: the model, every number with its source, and one Burger driven as the robot is (open
loop: ``hold_command``, ``open_loop_poses``; the simulated robot of ``lyapopt-tb3-sim
plant:=mujoco``); ``closed_loop``: the batch under the controller (``simulate_physics``) and a V
file's controller on it (``vfile_law``). Their public names, and the servo's, are all here.
"""

from ..servo import RPM as RPM
from ..servo import SERVOS as SERVOS
from ..servo import XL430_11V1 as XL430_11V1
from ..servo import XL430_12V as XL430_12V
from ..servo import Servo as Servo
from ..servo import Wheels as Wheels
from .burger import AXLE_ABOVE_BASE_LINK as AXLE_ABOVE_BASE_LINK
from .burger import BASE_INERTIA as BASE_INERTIA
from .burger import BASE_MASS as BASE_MASS
from .burger import CASTER_MASS as CASTER_MASS
from .burger import CONTACT_SOLIMP as CONTACT_SOLIMP
from .burger import CONTACT_SOLREF as CONTACT_SOLREF
from .burger import LIDAR_MASS as LIDAR_MASS
from .burger import MAX_TIMESTEP as MAX_TIMESTEP
from .burger import NOSLIP_ITERATIONS as NOSLIP_ITERATIONS
from .burger import SETTLE_TIME as SETTLE_TIME
from .burger import TIRE_FRICTION as TIRE_FRICTION
from .burger import TOTAL_MASS as TOTAL_MASS
from .burger import WHEEL_INERTIA as WHEEL_INERTIA
from .burger import WHEEL_MASS as WHEEL_MASS
from .burger import WHEEL_RADIUS as WHEEL_RADIUS
from .burger import WHEEL_SEPARATION as WHEEL_SEPARATION
from .burger import WHEEL_WIDTH as WHEEL_WIDTH
from .burger import Burger as Burger
from .burger import Held as Held
from .burger import burger_mjcf as burger_mjcf
from .burger import burger_model as burger_model
from .burger import hold_command as hold_command
from .burger import open_loop_poses as open_loop_poses
from .burger import placed as placed
from .burger import steps_per_period as steps_per_period
from .burger import wheel_load_inertia as wheel_load_inertia
from .burger import yaw_of as yaw_of
from .closed_loop import MOVING_SPEED as MOVING_SPEED
from .closed_loop import REST_SPEED as REST_SPEED
from .closed_loop import batched as batched
from .closed_loop import motor_phases as motor_phases
from .closed_loop import simulate_physics as simulate_physics
from .closed_loop import vfile_law as vfile_law
