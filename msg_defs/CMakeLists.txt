cmake_minimum_required(VERSION 3.21)
project(energy_planner_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(std_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/ErrorCode.msg"
  "msg/Waypoint.msg"
  "msg/Payload.msg"
  "msg/Obstacle.msg"
  "msg/PlanOptions.msg"
  "msg/TrajectoryProblem.msg"
  "msg/ConstraintReport.msg"
  "msg/BaselineReport.msg"
  "msg/TrajectoryPlan.msg"
  "msg/CostModel.msg"
  "msg/ObjectArrival.msg"
  "msg/ArrivalError.msg"
  "msg/ScheduledTask.msg"
  "msg/Schedule.msg"
  "srv/PlanTrajectory.srv"
  "srv/GetCostModel.srv"
  "srv/PlanBasePlacement.srv"
  "action/PlanTrajectory.action"
  "action/BuildCostModel.action"
  DEPENDENCIES builtin_interfaces geometry_msgs std_msgs trajectory_msgs action_msgs
)

# ROS 2 installed from the Python package index: the exported targets
# <pkg>::<pkg>__rosidl_generator_py carry the include directory of the interpreter
# the wheels were built with, which does not exist here. Point them at this
# interpreter. On an apt-installed ROS 2 the directories exist and nothing changes.
get_property(_imported_targets DIRECTORY PROPERTY IMPORTED_TARGETS)
set(_stale_python_includes FALSE)
foreach(_target IN LISTS _imported_targets)
  if(_target MATCHES "__rosidl_generator_py$")
    get_target_property(_includes ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    foreach(_dir IN LISTS _includes)
      if(NOT EXISTS "${_dir}")
        set(_stale_python_includes TRUE)
      endif()
    endforeach()
  endif()
endforeach()
if(_stale_python_includes)
  find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module NumPy)
  foreach(_target IN LISTS _imported_targets)
    if(_target MATCHES "__rosidl_generator_py$")
      set_target_properties(${_target} PROPERTIES
        INTERFACE_INCLUDE_DIRECTORIES "${Python3_INCLUDE_DIRS};${Python3_NumPy_INCLUDE_DIRS}")
    endif()
  endforeach()
endif()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
