/* Empty Unity configuration. cjson's vendored unity_internals.h includes
 * "../examples/unity_config.h" unconditionally; the core tests add
 * -Itests/unit/core/unity_shim/include so that path resolves here. */
#ifndef CORE_UNITY_CONFIG_H
#define CORE_UNITY_CONFIG_H
#endif
