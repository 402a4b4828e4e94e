# One registered RGB-D observation of the agent, the unit of work of the node graph.
# In lock-step mode (simulation) the policy answers each frame with one NavAction of the
# same episode and step; in free-running mode (robot) frames arrive at camera rate.

std_msgs/Header header            # stamp: capture time; frame_id: the map frame of camera_pose ("map")
uint32 episode                    # episode counter of the source (increments on every reset; 0 on a robot)
uint32 step                       # step index within the episode (0 = the frame after reset);
                                  # free-running: a sequence number
string scene                      # scene name, e.g. "FloorPlan26"; empty on a robot

sensor_msgs/Image rgb             # colour image, encoding rgb8
sensor_msgs/Image depth           # depth along the optical axis, encoding 32FC1 in metres;
                                  # NaN where nothing was hit (no return); same size as rgb
sensor_msgs/CameraInfo camera_info  # pinhole intrinsics K of rgb and depth (registered, same size);
                                  # camera_info.header.frame_id is the optical frame
geometry_msgs/Pose camera_pose    # pose of the camera optical frame (z forward, x right, y down)
                                  # in header.frame_id (map: x/y horizontal, z up)

# RelCls only (ground-truth instances); empty on a robot and in SGGen:
sensor_msgs/Image instances       # instance id per pixel, encoding 16UC1, 0 = no object
uint16[] instance_ids             # the ids that appear in `instances` (ascending)
string[] instance_labels          # label (object class) of each id in instance_ids
string[] instance_object_ids      # ground-truth object id of each (e.g. "Apple|-00.47|+01.15|+00.48")
