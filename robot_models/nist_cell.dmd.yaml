# The NIST SSM testbed cell (NISTIR 7851 §2-3) as Drake model directives: the under-slung
# robot on its rail and the static workcell (floor, rail columns and beam, conveyor, the two
# scanners), both welded to the world with R = W. A scenario's `directives:` replaces this
# list; ssm_diagram/scenario.py loads it as the default.
directives:
- add_model:
    name: testbed_robot
    file: package://ssm_models/testbed_robot.urdf
- add_weld:
    parent: world
    child: testbed_robot::rail_base
- add_model:
    name: workcell
    file: package://ssm_models/workcell.sdf
- add_weld:
    parent: world
    child: workcell::workcell_base
