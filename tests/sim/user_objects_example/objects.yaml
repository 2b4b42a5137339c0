# Example user objects for --objects-file (fsg.sim.user_objects): paths relative to this file.
- name: clear_case
  mesh: box_mm.obj          # an OBJ in millimetres
  scale: 0.001
  material: clear_plastic   # transparent: mass from the mesh volume x 1200 kg/m^3
- name: steel_can
  mesh: cylinder.urdf       # a URDF: its first link's visual mesh, origin and scale; mass 0.12 kg
  material: steel
- name: plastic_cup
  mesh: cylinder.obj
  material: plastic
  mass_kg: 0.05
  upright_prob: 0.5
