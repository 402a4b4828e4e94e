"""Messages of simulator observations for tests that play the role of a node."""
import numpy as np

from essg_graph.conversions import array_to_image, pose_from_xyz_yaw
from essg_interfaces.msg import RGBDFrame


def frame_msg(obs, episode=1, step=0) -> RGBDFrame:
    msg = RGBDFrame(episode=episode, step=step, scene=obs.scene)
    msg.header.frame_id = 'map'
    msg.rgb = array_to_image(obs.rgb, 'rgb8')
    msg.depth = array_to_image(obs.depth, '32FC1')
    msg.instances = array_to_image(obs.instances, '16UC1')
    ids = sorted(obs.instance_labels)
    msg.instance_ids = ids
    msg.instance_labels = [obs.instance_labels[i] for i in ids]
    msg.instance_object_ids = [obs.instance_object_ids[i] for i in ids]
    msg.camera_info.k = np.asarray(obs.K, float).ravel().tolist()
    msg.camera_info.width, msg.camera_info.height = obs.rgb.shape[1], obs.rgb.shape[0]
    msg.camera_pose = pose_from_xyz_yaw(obs.camera_position, obs.camera_yaw)
    return msg
