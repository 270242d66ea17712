# The default scene with obstacles (issue 10): a shelf where the paper's scenario 1 drawing had to
# go around (the grey block of scenario1.svg, x 300..480 mm, y 250..430 mm), a post to the left
# of the base and an irregular rock above the workspace. Meshes are relative to this file.
# `armop plan --scene scenes/powercube-2dof/scene-obstacles.yaml --auto --from X,Y --to X,Y`
# plans around them; `armop info` lists what loaded. The shelf sits at the shoulder's height
# within link 1's length: link 1 can never point at it, so it splits the workspace into the
# region above it and the region below it (a plan between the two fails with "no path").
extends: scene.yaml
name: powercube-2dof-obstacles
description: PowerCube arm with a shelf (OBJ), a post (box) and a rock (binary STL)

robot:
  collision:                     # capsules around the links in the arm's plane
    link_radius: [0.05, 0.045]   # [m], PowerCube PR 90 modules (assumption until measured)
    tool_radius: 0.03            # sphere at the tool centre point [m]
    margin: 0.01                 # required clearance [m]

obstacles:
  - name: shelf
    mesh: meshes/shelf.obj       # millimetres
    scale: 0.001
    position: [0.39, 0.34, 0.0]
    rpy_deg: [0, 0, 0]
  - name: post
    box: [0.06, 0.40, 0.20]
    position: [-0.40, 0.20, 0.0]
  - name: rock
    mesh: meshes/rock.stl        # metres
    position: [0.05, 0.98, 0.02]
    rpy_deg: [0, 0, 30]
