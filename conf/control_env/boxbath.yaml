# @package control
# boxbath has no kinematic shape to control: dpi.control stops with an error naming env.
methods: []
