# One room of a floor plan (a generated house's, or a robot's map segmentation).
string id
string room_type            # kitchen, living_room, bedroom, bathroom, ...
geometry_msgs/Polygon floor # the floor polygon in the header's frame (z = floor height)
