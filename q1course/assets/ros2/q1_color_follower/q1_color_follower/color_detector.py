"""color_detector: /camera/image_raw -> /target_position, the article's node.

The logic is q1course's (``q1course.ros2_nodes.ColorDetectorCore``: the article's HSV detector
with the parameters of lesson 8's file); this node only converts messages. Unlike the article's,
it stamps the PointStamped with the image's stamp, so camera-to-command latency is measurable.
"""

import rclpy
from cv_bridge import CvBridge, CvBridgeError
from geometry_msgs.msg import PointStamped
from rclpy.node import Node
from sensor_msgs.msg import Image

from q1course.params import ParameterError
from q1course.ros2_nodes import ColorDetectorCore, declared_parameters, log
from q1course.vision import draw_target


class ColorDetector(Node):

    def __init__(self):
        super().__init__('color_detector')
        declared = declared_parameters('color_detector')
        for name, default in declared.items():
            self.declare_parameter(name, default)
        self.core = ColorDetectorCore(
            {name: self.get_parameter(name).value for name in declared})
        self.bridge = CvBridge()
        self.subscription = self.create_subscription(
            Image, '/camera/image_raw', self.image_callback, 10)
        self.publisher = self.create_publisher(PointStamped, '/target_position', 10)
        # The article's annotated window, as a topic (rqt_image_view): a robot has no screen.
        self.debug_publisher = self.create_publisher(Image, '/color_detector/debug_image', 10)
        self.get_logger().info('color_detector: /camera/image_raw -> /target_position')

    def image_callback(self, msg):
        try:
            bgr = self.bridge.imgmsg_to_cv2(msg, desired_encoding='bgr8')
        except CvBridgeError as error:
            log(self.get_logger(), ColorDetectorCore.conversion_failed(error))
            return
        stamp_ns = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        detection, lines = self.core.on_image(bgr, stamp_ns)
        log(self.get_logger(), lines)
        if detection is not None:
            point = PointStamped()
            point.header.stamp = msg.header.stamp  # the image's time, not now()
            point.header.frame_id = 'camera_frame'
            point.point.x = float(detection.target.x)
            point.point.y = float(detection.target.y)
            point.point.z = 0.0
            self.publisher.publish(point)
        if self.debug_publisher.get_subscription_count() > 0:
            target = None if detection is None else detection.target
            debug = self.bridge.cv2_to_imgmsg(draw_target(bgr, target), encoding='bgr8')
            debug.header = msg.header
            self.debug_publisher.publish(debug)


def main(args=None):
    rclpy.init(args=args)
    try:
        node = ColorDetector()
    except ParameterError as error:
        rclpy.logging.get_logger('color_detector').fatal(f'bad parameter: {error}')
        rclpy.shutdown()
        return 1
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    main()
