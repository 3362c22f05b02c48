/* Shared bits of the core Unity tests (each test_*.c is its own binary). */
#ifndef CORE_TEST_H
#define CORE_TEST_H
#include <math.h>
#include "unity.h"
#define PI_D 3.14159265358979323846
void setUp(void) {}
void tearDown(void) {}
#endif
