# The affordance vocabulary: one place, read by specs, writers and docs.
# `default` is the ARL AffPose set (ids 1..9, 0 = background). `mappings` translate our ids to
# other public label sets; `null` means the set has no such label (the pixel becomes background
# when exporting to that set).
default:
  1: grasp
  2: screw
  3: scoop
  4: pound
  5: support
  6: cut
  7: wrap-grasp
  8: contain
  9: clamp
sets:
  umd:        # UMD part-affordance dataset (Myers et al. 2015), 0 = background
    1: grasp
    2: cut
    3: scoop
    4: contain
    5: pound
    6: support
    7: wrap-grasp
  iit-aff:    # IIT-AFF (Nguyen et al. 2017), 0 = background
    1: contain
    2: cut
    3: display
    4: engine
    5: grasp
    6: hit
    7: pound
    8: support
    9: w-grasp
mappings:     # our name -> name in that set
  umd:
    grasp: grasp
    screw: null
    scoop: scoop
    pound: pound
    support: support
    cut: cut
    wrap-grasp: wrap-grasp
    contain: contain
    clamp: null
  iit-aff:
    grasp: grasp
    screw: engine      # IIT-AFF labels a drill's working end "engine"
    scoop: contain     # IIT-AFF labels spoon/ladle bowls "contain"
    pound: pound
    support: support
    cut: cut
    wrap-grasp: w-grasp
    contain: contain
    clamp: grasp       # IIT-AFF has no clamp; jaws are grasped
