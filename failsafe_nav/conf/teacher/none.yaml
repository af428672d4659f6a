# @package _global_
# No teacher: the agent learns from its reward alone.
teacher: null
