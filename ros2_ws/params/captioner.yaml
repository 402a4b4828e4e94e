# Parameters of the captioner node (essg_graph/captioner_node.py; docs/captioning.md).
/**:
  ros__parameters:
    # also say size and height comparisons ("the bed is bigger than the desk"); off keeps captions readable
    comparisons: false
    # at most this many relation sentences per step, the rest said in later steps; 0: no limit
    max_relation_sentences: 0
    # publish an empty essg/caption_delta for a step that adds nothing (one message per captioned step)
    publish_empty_deltas: false
