# A frame's depth at reduced resolution with its camera: what the global graph's visibility test
# needs to tell which of its nodes the camera should have seen (in view, not occluded, large
# enough) without the full frame. Missing those is negative evidence of their existence.

sensor_msgs/Image depth           # 32FC1 metres, NaN = no return; each pixel is the nearest return of a
                                  # binning x binning block of the frame (an occluder anywhere in the block occludes)
sensor_msgs/CameraInfo camera_info  # the full frame's intrinsics; binning_x = binning_y = the block size
geometry_msgs/Pose camera_pose    # the optical frame (z forward, x right, y down) in map
