# The Q1 colour follower's parameters, in the layout of a ROS 2 parameters file: one section per
# node, `ros__parameters` inside. q1course.params.load() reads it; lesson 9 hands the same file to
# `ros2 launch`. Types are ROS 2's: a double is written with a decimal point (30.0, not 30).
# The values are the article's (HSV ranges, 5x5 kernel, kp = 0.01 at 640 px, 0.2 / 0.05 m/s,
# 30 px) and the course's safety limits. Units: pixels (px), metres, seconds, radians.

color_detector:
  ros__parameters:
    lower1: [0, 100, 100]       # HSV, OpenCV's hue 0..179: red wraps around, so two ranges
    upper1: [10, 255, 255]
    lower2: [160, 100, 100]
    upper2: [179, 255, 255]
    kernel_size: 5              # px, odd: morphological open then close
    min_area: 0.0               # px: smaller blobs count as no target

simple_controller:
  ros__parameters:
    kp: 0.01                    # rad/s per px of error (for a 640 px image)
    image_width: 640            # px
    image_center_x: 320.0       # px: the column that counts as straight ahead
    max_angular: 1.0            # rad/s: clamp on angular.z
    v_fast: 0.2                 # m/s when the target is centred
    v_slow: 0.05                # m/s otherwise
    center_tolerance: 30.0      # px: |error| below this counts as centred
    on_lost: search             # without a target: search (turn in place) or stop
    search_rate: 0.5            # rad/s while searching
    stop_area: 0.0              # px: stop driving when the blob is this big; 0.0 = never (article)

safety_layer:
  ros__parameters:
    max_linear: 0.2             # m/s: |linear.x| limit
    max_angular: 1.0            # rad/s: |angular.z| limit
    max_linear_accel: 0.5       # m/s^2: 0 -> 0.2 m/s takes 0.4 s
    max_angular_accel: 10.0     # rad/s^2: 0 -> 1 rad/s takes 0.1 s
    timeout: 0.5                # s without a fresh command before ramping to a stop
