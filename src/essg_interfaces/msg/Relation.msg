# A directed edge of a scene graph: "<subject> <predicate> <object>", e.g. "apple on table".

uint32 subject_id                 # ObjectNode.id of the subject
uint32 object_id                  # ObjectNode.id of the object
string predicate                  # one of the 16 predicates of docs/relationships.md
float32 score                     # confidence of the predicate, in [0, 1]
