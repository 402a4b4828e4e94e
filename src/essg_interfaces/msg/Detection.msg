# One object instance found in an RGB-D frame by a detector.

uint16 instance_id                # id of the instance in DetectionArray.mask (1..65535, 0 = background)
string label                      # most likely class (the project's label set, essg_graph.labels)
float32 score                     # detector confidence of `label`, in [0, 1]
sensor_msgs/RegionOfInterest box  # 2D bounding box in pixels of the frame
uint32 pixel_count                # number of mask pixels
