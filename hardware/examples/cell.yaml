# An example cell YAML for a real ADQN cell: a Flexiv Rizon 4, one RealSense D435 on its flange and a
# Robotiq 2F-85 on RS-485. Copy it, replace every serial number, port and measured pose with your own,
# then check it with `adqn doctor --cell cell.yaml` before anything moves.
#
# Units: metres, radians, seconds, newtons. Frames: `base` is the robot base (x forward, y left, z up);
# poses are given as position + quaternion (x, y, z, w). Keys not listed keep the defaults of
# hardware.config.CellConfig; an unknown key is an error, so a typo never passes silently.
# The same file also builds the simulated twin of the cell (`--backend sim --cell cell.yaml`).

# --- Where objects are picked -----------------------------------------------------------------------
workspace:            # axis-aligned box in the base frame; the heightmap covers exactly this footprint
  x_min: 0.36         # near edge, m in front of the base (top-down grasps stay reachable from here on)
  x_max: 0.808        # far edge: 0.448 m deep, VPG's workspace size
  y_min: -0.224       # right edge (y points left)
  y_max: 0.224        # left edge: 0.448 m wide, centred on the base's x axis
  z_min: 0.0          # table top
  z_max: 0.30         # tallest object or pile the heightmap keeps, m above the table
table_height: 0.0     # table top z in the base frame; measure it with the TCP touching the table
tcp_offset: 0.20      # flange to the point between the fingertips along the flange z axis (2F-85 + coupling)

# --- Where the arm goes between picks ---------------------------------------------------------------
bin_position: [0.30, 0.45, 0.0]   # centre of the bin floor in the base frame: picked objects go here
bin_size: [0.24, 0.24, 0.08]      # bin inside length, width and wall height
approach_height: 0.15             # pre-grasp height above the grasp point
lift_height: 0.20                 # lift after closing, before the carry to the bin
push_length: 0.10                 # length of a shift (a straight push with the jaws closed)
# Joint postures (rad, joint1 ... joint7) keep their defaults: home [0, -40, 0, 90, 0, 40, 0] deg, the
# observation posture that shows the wrist camera the whole workspace, and the rest posture beside it.

# --- Cameras: where each one is mounted (one entry per camera named under `real.cameras`) ------------
cameras:                          # the mount of every camera, fixed or on the flange
  - name: wrist                   # the name `real.cameras` and `adqn calibrate --camera` use
    mount: flange                 # on the flange: the pose below is T_flange_cam (a fixed camera: T_base_cam)
    position: [0.06, 0.0, 0.04]   # nominal (CAD) mount: 6 cm off the flange axis, 4 cm up
    quat_xyzw: [0.0, 0.0, 0.7071067811865476, 0.7071067811865476]  # optical z along the flange z
    # The calibration file below replaces this nominal pose with the measured one.
    width: 640                    # colour stream the heightmaps are made from (depth is aligned to it)
    height: 480                   #   (real.cameras must give the wrist the same resolution)
    fx: 610.0                     # colour intrinsics, px: replace with your camera's factory values
    fy: 609.0                     #   (a D435 at 640 x 480 reads fx, fy about 607-612, cx 314-321, cy 238-248)
    cx: 318.0                     # principal point, px
    cy: 243.0                     #   (from the factory calibration: `rs-enumerate-devices -c`)
    min_depth: 0.18               # nearer depth is treated as invalid, m
    max_depth: 3.0                # farther depth is treated as invalid, m

# --- Motion planning (ruckig, time-optimal and jerk-limited) ---------------------------------------
motion:                           # limits the trajectory generator plans under
  velocity_scale: 0.5             # plan at half the Rizon 4's joint-velocity limits while commissioning;
                                  # must not exceed real.safety.velocity_scale (the file is refused if so)
  cartesian_speed: 0.25           # TCP speed cap on straight-line moves (descend, lift, push), m/s
  # max_velocity keeps the Rizon 4's limits, 120/120/140/140/280/280/280 deg/s; acceleration and jerk
  # limits are not published by Flexiv: the defaults are conservative choices.

# --- The gripper as the pick logic sees it ------------------------------------------------------------
gripper:                          # the jaws' parameters the primitives use
  max_width: 0.085                # 2F-85 stroke, m; must equal real.gripper.max_width
  speed: 0.10                     # jaw speed, m/s (the 2F-85 does 0.02 - 0.15)
  force: 60.0                     # grip force, N (20 - 235)
  min_held_width: 0.004           # jaws closed below this: nothing was grasped
  finger_thickness: 0.010         # a finger pad along the closing axis, m (--jaw-clearance reads both)
  finger_width: 0.022             # a finger pad across the closing axis, m

# --- The physical devices -----------------------------------------------------------------------------
real:                             # this section makes the file a real cell's (RealCellConfig)
  robot:                          # the Rizon 4, reached through flexivrdk
    serial: Rizon4-123456         # the robot's serial number, as on its controller: replace
    rdk_series: "1.9"             # flexivrdk line to require: 1.9.x drives robot software v3.11
    command_mode: stream          # joint positions streamed at stream_rate (or `primitive`: MoveJ/MoveL)
    stream_rate: 100.0            # Hz, the non-real-time maximum
  cameras:                        # RealSense D435s, found by serial number
    - name: wrist                 # matches the mount of the same name above
      serial: "123456789012"      # the D435's serial (quoted: a number would lose leading zeros); replace
      width: 640                  # colour resolution: must match the mount's width and height
      height: 480                 #   (the heightmaps need colour and depth aligned to it)
      depth_width: 848            # Intel's best D435 depth mode
      depth_height: 480           #   (aligned to the colour stream on capture)
      fps: 30                     # colour and depth frame rate
  gripper:                        # the jaws' device
    type: robotiq                 # a 2F-85 over Modbus RTU (`flexiv` drives it through the robot instead)
    port: /dev/ttyUSB0            # the RS-485 adapter; a /dev/serial/by-id/... name survives re-plugging
    slave_id: 9                   # the 2F-85's factory Modbus id
    baudrate: 115200              # 8N1
    max_width: 0.085              # stroke, m: the same as gripper.max_width above
  calibration_file: calibration/wrist.json   # written by `adqn calibrate --backend real --cell cell.yaml
                                             #   --out ...`; relative paths are relative to this file
  calibrated_camera: wrist        # the camera that file belongs to (default: the first one)
  require_calibration: true       # refuse to move without a valid calibration file
  max_calibration_age_days: 30    # older calibrations are flagged by `adqn doctor`
  safety:                         # every trajectory is checked against these before it is sent
    velocity_scale: 0.5           # fraction of the joint-velocity limits any trajectory may reach
    table_margin: 0.005           # the TCP stays this far above the table, m
    box:                          # the flange and TCP stay inside this base-frame box, m: it holds the
      x_min: 0.10                 #   workspace, the bin and the postures above, and keeps the wrist
      x_max: 0.95                 #   clear of the robot's own base; shrink it to your cell's fences
      y_min: -0.75                # right edge: the rest posture parks the flange near y = -0.65
      y_max: 0.70                 # left edge: the bin is at y = 0.45
      z_min: -0.05                # a little below the table: the TCP keeps table_margin above it anyway
      z_max: 1.00                 # top: the arcs between the postures stay below it
