# The rooms of the current scene (empty: one room, or no floor plan known). Latched: published on
# every episode reset by sim_bridge, reliable and transient-local, so late joiners get it.
std_msgs/Header header
string scene
Room[] rooms
