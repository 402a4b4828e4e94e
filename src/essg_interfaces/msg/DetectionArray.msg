# The detections of one frame; their masks share one instance image.

std_msgs/Header header            # stamp and frame_id copied from the RGBDFrame
uint32 episode                    # episode and step of the RGBDFrame
uint32 step
string detector                   # which detector produced them ("relcls", "maskrcnn", ...)
Detection[] detections
sensor_msgs/Image mask            # 16UC1: pixel value = Detection.instance_id, 0 = none
