INCLUDE f405_map.ld
MEMORY
{
    BOOT (rx)  : ORIGIN = 0x08000000, LENGTH = 32K
    RAM  (rwx) : ORIGIN = 0x20000100, LENGTH = 128K - 256
}
ENTRY(boot_reset)
SECTIONS
{
    .isr_vector : { KEEP(*(.isr_vector)) } > BOOT
    .text : { *(.text .text.*) *(.rodata .rodata.*) . = ALIGN(4); } > BOOT
    .bss (NOLOAD) : { *(.bss .bss.* COMMON) } > RAM
    _boot_estack = ORIGIN(RAM) + LENGTH(RAM);
    /DISCARD/ : { *(.ARM.attributes) *(.data .data.*) }
}
