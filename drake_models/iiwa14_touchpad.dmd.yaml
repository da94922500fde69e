# The KUKA LBR iiwa 14 on a fixed base with the DigiTact touchpad on its flange.
# Load with digitact.service.models.AddRobotModel (it registers
# package://digitact_models and adds the optional payload from configuration).
directives:
- add_model:
    name: iiwa
    file: package://digitact_models/iiwa14.sdf
- add_weld:
    parent: world
    child: iiwa::iiwa_link_0
- add_model:
    name: touchpad
    file: package://digitact_models/touchpad.sdf
# The pad's mounting face sits on the flange, 0.045 m out along +z of
# iiwa_link_7; its touch surface is 0.020 m further out.
- add_weld:
    parent: iiwa::iiwa_flange
    child: touchpad::touchpad
