add_executable(example_act_loop act_loop.cc)
target_link_libraries(example_act_loop PRIVATE cadp_client absl::flags absl::flags_parse
                      absl::str_format)
cadp_warnings(example_act_loop)
