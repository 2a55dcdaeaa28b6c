"""simple_controller: /target_position -> /cmd_vel, the article's node, with a safety layer.

The logic is q1course's (``q1course.ros2_nodes.SimpleControllerCore``: the article's P
controller, then lesson 8's safety layer: limits, acceleration, watchdog, e-stop). Unlike the
article's, a target lost for longer than the safety timeout does not leave the robot driving on
its last command: a timer publishes the ``on_lost`` command (zero with ``stop``, turning in place
with ``search``). ``/emergency_stop`` (std_msgs/Bool) true holds /cmd_vel at zero until false.
"""

import rclpy
from geometry_msgs.msg import PointStamped, Twist
from rclpy.node import Node
from std_msgs.msg import Bool

from q1course.params import ParameterError
from q1course.ros2_nodes import SimpleControllerCore, declared_parameters, forward_logging, log


class SimpleController(Node):

    def __init__(self):
        super().__init__('simple_controller')
        forward_logging(self.get_logger())  # the safety layer's events, in this node's log
        declared = declared_parameters('simple_controller')
        for name, default in declared.items():
            self.declare_parameter(name, default)
        self.core = SimpleControllerCore(
            {name: self.get_parameter(name).value for name in declared})
        self.publisher = self.create_publisher(Twist, '/cmd_vel', 10)
        self.subscription = self.create_subscription(
            PointStamped, '/target_position', self.target_callback, 10)
        self.estop_subscription = self.create_subscription(
            Bool, '/emergency_stop', self.estop_callback, 10)
        self.timer = self.create_timer(self.core.timer_period, self.timer_callback)
        self.get_logger().info('simple_controller: /target_position -> /cmd_vel')

    def now(self):
        """The node's clock in seconds (simulation time with use_sim_time:=true)."""
        return self.get_clock().now().nanoseconds * 1e-9

    def publish(self, command):
        twist = Twist()
        twist.linear.x = float(command.linear_x)
        twist.angular.z = float(command.angular_z)
        self.publisher.publish(twist)

    def target_callback(self, msg):
        command, lines = self.core.on_target(msg.point.x, msg.point.y, self.now())
        log(self.get_logger(), lines)
        self.publish(command)

    def timer_callback(self):
        command, lines = self.core.on_timer(self.now())
        log(self.get_logger(), lines)
        if command is not None:
            self.publish(command)

    def estop_callback(self, msg):
        command, lines = self.core.on_estop(bool(msg.data), self.now())
        log(self.get_logger(), lines)
        self.publish(command)


def main(args=None):
    rclpy.init(args=args)
    try:
        node = SimpleController()
    except ParameterError as error:
        rclpy.logging.get_logger('simple_controller').fatal(f'bad parameter: {error}')
        rclpy.shutdown()
        return 1
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        # After an error in a callback the context is still up: leave the robot still, the last
        # word on /cmd_vel a zero. After Ctrl-C, Humble's rclpy has already shut the context down
        # (its signal handler), so nothing can be sent: the base driver's own command timeout
        # must stop the robot (see the README's safety notes).
        if rclpy.ok():
            node.publish(node.core.on_estop(True, node.now())[0])
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    main()
