add_executable(test_kernels test_kernels.cpp)
target_link_libraries(test_kernels PRIVATE mcdem_core)
add_test(NAME kernels COMMAND test_kernels)

add_executable(test_engine test_engine.cpp)
target_link_libraries(test_engine PRIVATE mcdem_core)
add_test(NAME engine COMMAND test_engine)

add_executable(test_checkpoint test_checkpoint.cpp)
target_link_libraries(test_checkpoint PRIVATE mcdem_core)
add_test(NAME checkpoint COMMAND test_checkpoint)

add_executable(test_order test_order.cpp)
target_link_libraries(test_order PRIVATE mcdem_core)
add_test(NAME order COMMAND test_order)
